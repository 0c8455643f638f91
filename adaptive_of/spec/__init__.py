"""The spec: the validated design description as frozen data, its strict table readers and the generic reader."""
