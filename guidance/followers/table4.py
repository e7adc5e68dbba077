"""Where the built-in followers' defaults live: ``table4.toml`` (the survey's Table 4 where it prints
them).  Its ``[common]`` table applies to every built-in follower, then each follower's own table."""

from pathlib import Path

PARAMS_FILE = Path(__file__).with_name("table4.toml")
