"""A design file's JSON: its text read exactly, the JSON Schema, and the schema's errors as messages.

:func:`read_json` parses the text of a design file keeping every number's
decimal text (``0.01`` stays ``1/100`` for :func:`fuzzyhinf.design_fields.exact_value`)
and refusing NaN, Infinity and repeated keys; :func:`validated_document`
checks a document against ``fuzzyhinf/schema/design-1.json``
(:func:`design_schema`) and turns the best schema error into a
:class:`~fuzzyhinf.errors.DesignError` naming the field.  jsonschema loads on
first use, so that ``import fuzzyhinf`` stays light.
"""
from __future__ import annotations

import copy
import json
import math
from collections.abc import Mapping
from importlib import resources
from typing import Any

from .errors import DesignError

__all__ = ["DecimalText", "read_json", "design_schema", "validated_document", "json_path", "REAL_EXPECTED"]


class DecimalText(float):
    """A JSON number that remembers the text it was written as."""

    def __new__(cls, text: str):
        obj = super().__new__(cls, text)
        obj.text = text
        return obj

    def __repr__(self) -> str:  # json.dump uses float.__repr__, not this
        return self.text

    def __deepcopy__(self, memo):
        return self


def _reject_constant(name: str):
    raise DesignError("", name, "finite JSON numbers only (NaN and Infinity are not JSON)")


class _ObjectWithDuplicate(dict):
    """A JSON object in which ``duplicate`` was written more than once (the last value is kept)."""

    duplicate: str = ""


def _object_refusing_duplicates(pairs: list) -> dict:
    """``object_pairs_hook`` of :func:`read_json`: mark an object whose keys repeat."""
    obj = dict(pairs)
    if len(obj) == len(pairs):
        return obj
    seen = set()
    for key, _ in pairs:
        if key in seen:
            marked = _ObjectWithDuplicate(pairs)
            marked.duplicate = key
            return marked
        seen.add(key)
    return obj  # pragma: no cover - unreachable (a shorter dict means a repeated key)


def _first_duplicate_key(value: Any, path: list) -> list | None:
    """Path ``[..., key]`` of the first repeated key in a parsed document, or None."""
    if isinstance(value, _ObjectWithDuplicate):
        return path + [value.duplicate]
    children = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for key, child in children:
        found = _first_duplicate_key(child, path + [key])
        if found is not None:
            return found
    return None


def read_json(text: str) -> Any:
    """Parse design JSON: decimal text kept, NaN/Infinity and repeated keys refused."""
    doc = json.loads(text, parse_float=DecimalText, parse_constant=_reject_constant,
                     object_pairs_hook=_object_refusing_duplicates)
    where = _first_duplicate_key(doc, [])
    if where is not None:
        raise DesignError(json_path(where), where[-1],
                          "each key once per JSON object (this one is written twice; "
                          "JSON readers would silently keep only the last value)")
    return doc



def design_schema() -> dict:
    """The JSON Schema of ``fuzzyhinf.design/1`` as a dict."""
    with resources.files("fuzzyhinf.schema").joinpath("design-1.json").open("r", encoding="utf-8") as fh:
        return json.load(fh)


_VALIDATORS: dict = {}


def _jsonschema():
    """``import jsonschema`` without its optional IRI format checker (``rfc3987_syntax``).

    jsonschema registers format checkers at import; when ``rfc3987_syntax`` is
    installed (jupyter-events pulls it in with JupyterLab) it builds a Lark
    grammar for the ``iri`` formats, about 2.5 s, on every first import.  The
    design schema uses no format, so the import is made with that module
    hidden (and then unhidden: a later ``import rfc3987_syntax`` works as
    usual; only jsonschema's own ``iri`` checks stay unregistered in this
    process).
    """
    import sys

    if "jsonschema" in sys.modules:
        return sys.modules["jsonschema"]
    hide = "rfc3987_syntax" not in sys.modules
    if hide:
        sys.modules["rfc3987_syntax"] = None  # an import of it raises ImportError, which jsonschema expects
    try:
        import jsonschema
    finally:
        if hide and sys.modules.get("rfc3987_syntax", 0) is None:
            del sys.modules["rfc3987_syntax"]
    return jsonschema


def _validator(valid: frozenset = frozenset()):
    """The (cached) jsonschema validator of :func:`design_schema`.

    ``valid`` names top-level sections already known to satisfy their part of
    the schema: their subschemas are replaced by ``{}`` (the one constraint
    across sections, the top-level ``allOf`` that asks for ``fuzzy`` and
    ``adaptation`` unless ``controller.kind`` is a baseline, is kept whole,
    so the verdict and the errors on a document are those of the full schema).
    """
    jsonschema = _jsonschema()

    if valid not in _VALIDATORS:
        schema = design_schema()
        cls = jsonschema.validators.validator_for(schema)
        if not _VALIDATORS:
            cls.check_schema(schema)
        if valid:
            schema = {**schema, "properties": {k: {} if k in valid else v for k, v in schema["properties"].items()}}
        _VALIDATORS[valid] = cls(schema)
    return _VALIDATORS[valid]


def json_path(parts) -> str:
    """A document path as a dotted field name: ``["fuzzy", "inputs", 0, "width"]`` -> ``"fuzzy.inputs[0].width"``."""
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += ("." if out else "") + str(p)
    return out


#: What a design number must be (the message of a value that is not one).
REAL_EXPECTED = "a finite number or a string holding a decimal or a ratio such as '0.01' or '1/3'"


def _schema_error(err) -> DesignError:
    """A :class:`DesignError` for a ``jsonschema.ValidationError``."""
    path = json_path(err.absolute_path)
    v = err.validator
    if v == "required":
        missing = [r for r in err.validator_value if r not in err.instance]
        name = missing[0] if missing else "?"
        return DesignError(json_path(list(err.absolute_path) + [name]), None, f"a required field '{name}'")
    if v == "additionalProperties":
        extra = sorted(k for k in err.instance if k not in err.schema.get("properties", {}))
        return DesignError(json_path(list(err.absolute_path) + [extra[0] if extra else "?"]),
                           err.instance.get(extra[0]) if extra else None,
                           "no such field (check its spelling; allowed: "
                           + ", ".join(sorted(err.schema.get("properties", {}))) + ")")
    if v == "anyOf" and any("$ref" in s and s["$ref"].endswith("/real") for s in err.validator_value) \
            or (v == "anyOf" and {"type": "number"} in err.validator_value):
        return DesignError(path, err.instance, REAL_EXPECTED)
    if v == "const":
        return DesignError(path, err.instance, f"{err.validator_value!r}")
    if v == "enum":
        return DesignError(path, err.instance, "one of " + ", ".join(repr(x) for x in err.validator_value))
    if v == "type":
        return DesignError(path, err.instance, f"a value of JSON type {err.validator_value}")
    if v in ("minItems", "maxItems"):
        return DesignError(path, err.instance, f"{v} {err.validator_value}")
    if v in ("minimum", "maximum"):
        what = "an integer" if err.schema.get("type") == "integer" else "a number"
        bound = f"{what} {'>=' if v == 'minimum' else '<='} {err.validator_value}"
        return DesignError(path, err.instance, _BOUNDED_FIELDS.get(path, bound))
    return DesignError(path, err.instance, err.message)


#: The range message of a bounded top-level field, with what it means.
_BOUNDED_FIELDS = {
    "n": "an integer from 1 to 12 (the plant order, the number of states x1..xn)",
    "m": "an integer from 0 to 6 (the order of the highest input derivative u^(m) in x_n' = f + g u^(m); "
         "0 for a plant x_n' = f(x) + g(x) u in which u itself enters, docs/equations.md §1)",
}


def validated_document(document: Any, valid: frozenset = frozenset()) -> dict:
    """A deep copy of ``document`` that satisfies the JSON Schema (else the best :class:`DesignError`);
    the top-level sections named in ``valid`` are known to satisfy theirs (see :func:`_validator`)."""
    jsonschema = _jsonschema()

    if not isinstance(document, Mapping):
        raise DesignError("", document, "a JSON object (a design document)")
    doc = copy.deepcopy(dict(document))
    _check_finite(doc, [])
    errors = sorted(_validator(valid).iter_errors(doc),
                    key=lambda e: (len(list(e.absolute_path)), list(map(str, e.absolute_path))))
    if errors:
        raise _schema_error(jsonschema.exceptions.best_match(errors))
    return doc


def _check_finite(value: Any, path: list) -> None:
    """Refuse a non-finite float anywhere in a document (a dict built in Python, not read from JSON)."""
    if isinstance(value, float) and not math.isfinite(value):
        raise DesignError(json_path(path), value, "a finite number")
    if isinstance(value, dict):
        for k, v in value.items():
            _check_finite(v, path + [k])
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _check_finite(v, path + [i])
