"""File input and output: the only code that reads and writes image and mesh files, and the
atomic writer (``files``) that recipe state, reports and depfiles are written through."""
