"""The `mmid baseline` command (interim: still registered by the stage itself)."""

from mmid.baseline import add_cli  # noqa: F401
