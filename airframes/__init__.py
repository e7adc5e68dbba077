"""Airframes: vehicle parameters as data files (one .toml per vehicle) and their typed record."""

from airframes.airframe import DEFAULT_AIRFRAME, Airframe, airframe_path, load_airframe

__all__ = ["DEFAULT_AIRFRAME", "Airframe", "airframe_path", "load_airframe"]
