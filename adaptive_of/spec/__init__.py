"""The spec: the validated design description as frozen data, its strict table readers and the generic reader.

The interface other packages import (``from adaptive_of.spec import NAME``; the architecture test forbids reaching
into a module from outside):

- ``AUTO``: ``gamma = "auto"``: the tool sizes each learning rate (or one entry of an array).
- ``AutoValue``: A number the tool chose where the spec left it to it (``gamma = "auto"``, ``theta_hat =
  "nominal"``).
- ``builtin_names``: Names of the designs shipped inside the package.
- ``DESIGNS_DIR``: PosixPath of reader
- ``expressions``: function of tables
- ``initial_estimates``: Initial estimates: numbers, ``"nominal"`` (every one) or an array mixing numbers and
  ``"nominal"``.
- ``is_builtin``: Is this spec the built-in design ``name`` as shipped (so that it reproduces the report)?
- ``learning_rates``: Learning rates: numbers, ``"auto"`` (every one) or an array mixing numbers and ``"auto"``.
- ``matrix``: function of tables
- ``NOMINAL``: ``theta_hat = "nominal"``: each initial estimate from the unknowns' nominal values.
- ``one_position``: [unknowns], [design] and [initial] of a plant with one position and len(names) estimates.
- ``positive``: function of tables
- ``projection``: Optional ``projection = [[lo, hi], ...]``: a box per estimate, beyond the report.
- ``PrecisionError``: A step asked in a precision the design's [target] does not declare (exit 1: the design refuses
  it).
- ``read_spec``: Validate the tables of a spec into a Spec; the class's own tables are read by ``read_class(name)``.
- ``REQUIREMENT_KEYS``: The keys of [requirements], each in the spec's own units.
- ``resolve_path``: The spec file for a built-in design name or a path to a TOML file.
- ``shown_name``: How messages name a spec file: a built-in by its file name, any other by its path.
- ``ClassTables``: What a plant class's reader returns: (its plant numbers, unknowns, design numbers, initial
  values).
- ``PlantTable``: A spec's [plant] table as its plant class read it: the class's own keys and values.
- ``Spec``: A validated design spec.
- ``TomlDocument``: A parsed TOML document (``tomllib.loads(text)``) or a table of one.
- ``Table``: A TOML table being consumed key by key; leftovers are unknown keys.
- ``Target``: The embedded target: loop rate, encoder, actuator limit and DAC, in the plant's own units.
- ``true_value``: The true value of an unknown (``theta_1``, ``b``, ``phi_2``), which simulation needs.
- ``Unknown``: What is known of one unknown plant parameter.
- ``unknown``: function of tables
- ``unknown_list``: function of tables
"""

# --- the interface: each name imported from its module on first use (PEP 562), so importing the package
# costs nothing and no import cycle can form through it; not cached, so a test's monkeypatch is seen
_LAZY = {
    "AUTO": "tables",
    "AutoValue": "model",
    "DESIGNS_DIR": "reader",
    "NOMINAL": "tables",
    "PrecisionError": "model",
    "REQUIREMENT_KEYS": "model",
    "ClassTables": "model",
    "PlantTable": "model",
    "Spec": "model",
    "TomlDocument": "model",
    "Table": "tables",
    "Target": "model",
    "Unknown": "model",
    "builtin_names": "reader",
    "expressions": "tables",
    "initial_estimates": "tables",
    "is_builtin": "reader",
    "learning_rates": "tables",
    "matrix": "tables",
    "one_position": "tables",
    "positive": "tables",
    "projection": "tables",
    "read_spec": "reader",
    "resolve_path": "reader",
    "shown_name": "reader",
    "true_value": "model",
    "unknown": "tables",
    "unknown_list": "tables",
}


from ..core import lazy_names  # noqa: E402 - after the table it serves

__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())


__all__ = [
    "AUTO",
    "AutoValue",
    "DESIGNS_DIR",
    "NOMINAL",
    "PrecisionError",
    "REQUIREMENT_KEYS",
    "ClassTables",
    "PlantTable",
    "Spec",
    "Table",
    "TomlDocument",
    "Target",
    "Unknown",
    "builtin_names",
    "expressions",
    "initial_estimates",
    "is_builtin",
    "learning_rates",
    "matrix",
    "one_position",
    "positive",
    "projection",
    "read_spec",
    "resolve_path",
    "shown_name",
    "true_value",
    "unknown",
    "unknown_list",
]
