"""Behaviour trees: the leaf base class, core composites/decorators and the YAML builder."""
