"""The file formats: ``points`` reads clouds (PLY, XYZ/CSV, OBJ, NPY) and
writes results; ``lines`` writes and reads feature lines as OBJ."""
