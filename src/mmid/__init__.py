"""mmid: the pipeline of the multi-modal indoor dataset for event-based monocular depth."""

__version__ = "0.1.0"
