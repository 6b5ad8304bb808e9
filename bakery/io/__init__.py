"""File input and output: the only modules of bakery that touch files."""
