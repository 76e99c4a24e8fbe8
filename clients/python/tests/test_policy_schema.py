"""The policy document's JSON Schema as the server serves it (``/v1/schemas/policy.json``,
the description ``/openapi.json`` holds too), checked against the documents this client
builds and the ones the server writes: one description of the format, and the client's
documents fit it."""

from __future__ import annotations

import copy
import json
import urllib.error
import urllib.request
from typing import Any

import jsonschema
import pytest

from territory_client.policy import policy_document


def get_json(url: str) -> Any:
    try:
        with urllib.request.urlopen(url, timeout=30) as reply:
            return json.loads(reply.read())
    except urllib.error.HTTPError as e:
        raise AssertionError(f"GET {url}: HTTP {e.code} {e.read()[:200]!r}") from None


def inlined(schema: Any, components: dict[str, Any], seen: tuple[str, ...] = ()) -> Any:
    """The schema with its ``#/components/schemas/...`` and ``#/$defs/...`` references
    replaced by what they name (the served schema may point into /openapi.json)."""
    if isinstance(schema, dict):
        ref = schema.get("$ref")
        if isinstance(ref, str) and ref.startswith(("#/components/schemas/", "#/$defs/")):
            name = ref.rsplit("/", 1)[1]
            if name in seen:  # a recursive schema: leave the loop open
                return {}
            rest = {k: v for k, v in schema.items() if k != "$ref"}
            target = inlined(components[name], components, (*seen, name))
            return {**target, **inlined(rest, components, seen)} if rest else target
        return {k: inlined(v, components, seen) for k, v in schema.items()}
    if isinstance(schema, list):
        return [inlined(v, components, seen) for v in schema]
    return schema


@pytest.fixture(scope="module")
def validator(server):
    schema = get_json(f"{server.http_url}/v1/schemas/policy.json")
    openapi = get_json(f"{server.http_url}/openapi.json")
    components = dict(openapi.get("components", {}).get("schemas", {}))
    components.update(schema.get("$defs", {}))
    resolved = inlined({k: v for k, v in schema.items() if k != "$defs"}, components)
    cls = jsonschema.validators.validator_for(resolved, default=jsonschema.Draft202012Validator)
    cls.check_schema(resolved)
    return cls(resolved)


def test_the_server_serves_the_schema_and_its_documents_fit(validator, rest):
    for name in ("paper-6x6/invader/nash", "paper-2x2/defender/minimax-q"):
        validator.validate(rest.get_policy(name).document)


def test_the_clients_documents_fit_it(validator, rest):
    for preset, role in (("paper-6x6", "invader"), ("paper-2x2", "defender")):
        game = rest.get_preset(preset).game
        validator.validate(policy_document(game, role, probabilities={}, algorithm="uniform"))


def test_it_refuses_what_the_server_refuses(validator, rest):
    doc = policy_document(rest.get_preset("paper-6x6").game, "invader", probabilities={})
    for broken in ("states", "role", "game"):
        bad = copy.deepcopy(doc)
        del bad[broken]
        assert not validator.is_valid(bad), f"a document without {broken!r}"
    bad = copy.deepcopy(doc)
    bad["role"] = "referee"
    assert not validator.is_valid(bad)
    bad = copy.deepcopy(doc)
    bad["surprise"] = 1  # the server reads documents with deny_unknown_fields
    assert not validator.is_valid(bad)
