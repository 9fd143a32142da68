"""The `mmid ingest` command (interim: still registered by the stage itself)."""

from mmid.ingest import add_cli  # noqa: F401
