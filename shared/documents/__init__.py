"""The documents the add-on and the solver exchange (mesh, request, solution), their files."""
