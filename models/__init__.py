"""Robot model files (URDF) shipped inside the package as chop_drake.models."""
