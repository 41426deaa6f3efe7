"""After the solver: fluid surface meshes (surface.py), pictures of a run (preview.py) and its report
(report.py)."""
