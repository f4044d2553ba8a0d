"""Controllers that fill the diagram's controller slot (CHOC and RAC)."""
