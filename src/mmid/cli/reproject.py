"""The `mmid reproject` command (interim: still registered by the stage itself)."""

from mmid.reproject import add_cli  # noqa: F401
