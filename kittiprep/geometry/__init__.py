"""Pure geometry over arrays: projection, motion compensation. No file I/O."""
