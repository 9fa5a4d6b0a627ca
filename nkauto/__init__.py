"""nkauto: behaviour-tree autonomy for a tethered micro-rover working around a planetary lander."""

__version__ = "0.2.0"
