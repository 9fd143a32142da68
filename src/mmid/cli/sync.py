"""The `mmid sync` command (interim: still registered by the stage itself)."""

from mmid.sync import add_cli  # noqa: F401
