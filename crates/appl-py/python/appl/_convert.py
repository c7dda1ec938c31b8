"""Conversions between Python values and what the Rust core takes."""

import json
import os

import numpy as np

from ._appl import ConfigError


def _config_error(field, message):
    e = ConfigError(f"{field}: {message}")
    e.field = field
    e.message = message
    return e


def levels(value):
    """`levels=`: an int, "inf" or None (continuous)."""
    if value is None:
        return "inf"
    if isinstance(value, bool):
        raise _config_error("levels", f"{value!r}: expected a whole number from 2 to 255, or 'inf'")
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, float) and value == float("inf"):
        return "inf"
    if isinstance(value, str):
        return value
    raise _config_error("levels", f"{value!r}: expected a whole number from 2 to 255, or 'inf'")


def nav_config(value):
    """`nav_config=`: None, a TOML file path, or a dict of NavConfig fields."""
    if value is None:
        return None
    if isinstance(value, dict):
        return json.dumps(value)
    if isinstance(value, (str, os.PathLike)):
        return os.fspath(value)
    raise _config_error("nav_config", f"{type(value).__name__}: expected a dict or a TOML file path")


def param_set(value, field="params"):
    """A parameter set: a name, 'k=v,…', a file path, or a dict {name: value}."""
    if isinstance(value, dict):
        return ",".join(f"{k}={v!r}" for k, v in value.items())
    if isinstance(value, (str, os.PathLike)):
        return os.fspath(value)
    raise _config_error(field, f"{type(value).__name__}: expected a name, 'key=value,…', a file or a dict")


def library(value):
    if value is None:
        return None
    if isinstance(value, (str, dict)):
        raise _config_error("library", "expected a list of parameter sets")
    return [param_set(v, f"library[{i}]") for i, v in enumerate(value)]


def action_bytes(action, field="action"):
    a = np.asarray(action, dtype="<f8").reshape(-1)
    return a.tobytes()


def action_index(action, field="action"):
    a = np.asarray(action)
    if a.size != 1 or not (np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.bool_)):
        if a.size == 1 and np.issubdtype(a.dtype, np.floating) and float(a.reshape(())) == int(a.reshape(())):
            return int(a.reshape(()))
        raise _config_error(field, f"{action!r}: expected one integer library index")
    return int(a.reshape(()))


def obs(value):
    """An observation for a model or trainer: the 721 features, or {'ranges', 'goal_direction'}."""
    if isinstance(value, dict):
        try:
            ranges, g = value["ranges"], value["goal_direction"]
        except KeyError as missing:
            raise _config_error("obs", f"the dict lacks {missing}") from None
        return (np.asarray(ranges, dtype="<f4").reshape(-1).tobytes(), float(g))
    return np.asarray(value, dtype="<f4").reshape(-1).tobytes()
