"""Bundled plants, one small file per plant; each defines ``make_plant() -> Plant``."""
