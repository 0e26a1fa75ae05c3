"""One-off studies run as scripts: GPU measurements, copy bandwidth, the GA's conventions, the authors' GA."""
