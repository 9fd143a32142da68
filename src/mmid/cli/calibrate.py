"""The `mmid calibrate` command (interim: still registered by the stage itself)."""

from mmid.calibrate import add_cli  # noqa: F401
