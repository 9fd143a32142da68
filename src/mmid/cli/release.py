"""The `mmid release` command (interim: still registered by the stage itself)."""

from mmid.release import add_cli  # noqa: F401
