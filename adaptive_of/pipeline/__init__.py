"""The library's steps: load a spec, derive and prove, generate C, simulate, the main job."""
