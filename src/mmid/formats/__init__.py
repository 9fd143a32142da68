"""The files mmid reads and writes, apart from any stage that uses them.

- ``files``: atomic outputs, deterministic JSON, SHA-256.
- ``npy``: stacks of frames as ``.npy``, streamed a frame at a time.
- ``arrow``: Parquet columns to and from numpy, without pandas.
- ``pqint``, ``pqjoin``: the integer-column Parquet writer (Arrow's exact page bytes) and the
  reader of joined Parquet files, behind ingest's event tables.
- ``npz``: the release's sample files, deterministic, numpy-readable.
- ``rosmsgs``: the ROS message definitions of the rig's drivers.
"""
