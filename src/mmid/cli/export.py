"""The `mmid export` command (interim: still registered by the stage itself)."""

from mmid.export import add_cli  # noqa: F401
