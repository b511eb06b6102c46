"""The independent OpenAPI 3 validator of the HTTP tests: openapi-core and
openapi-schema-validator, not the project's code, check live responses
against openapi.yaml.

It reads one JSON request per line on stdin and answers one line on stdout,
`ok` or `error: <what is wrong>`:

  {"response": {"method", "path", "query", "status", "content_type", "body"}}
      a response as received (body: its text), checked against the
      operation that the path and method find;
  {"schema": NAME, "value": ...}
      a value (an event's data) checked against a component schema.

usage: validate.py OPENAPI_YAML
"""

import json
import sys

import yaml
from openapi_core import Config, OpenAPI
from openapi_core.testing import MockRequest, MockResponse
from openapi_schema_validator import OAS30Validator, oas30_format_checker

with open(sys.argv[1], encoding="utf-8") as f:
    spec_dict = yaml.safe_load(f)
# `/openapi.yaml` is a YAML document: read it as one.
# The CSV tables and lines, the SVG plots and the dashboard's page and assets are text: read them as such.
def text(body, **_parameters):
    return body.decode("utf-8") if isinstance(body, bytes) else body


config = Config(
    extra_media_type_deserializers={
        "application/yaml": yaml.safe_load,
        **{m: text for m in ["image/svg+xml", "text/html", "text/javascript", "text/css", "text/csv"]},
    }
)
api = OpenAPI.from_dict(spec_dict, config=config)
server = spec_dict["servers"][0]["url"]


def check_response(r):
    request = MockRequest(server, r["method"].lower(), r["path"], args=r.get("query") or {})
    response = MockResponse(
        r["body"].encode("utf-8"),
        status_code=r["status"],
        content_type=r["content_type"],
    )
    api.validate_response(request, response)


def check_schema(name, value):
    root = {"$ref": f"#/components/schemas/{name}", "components": spec_dict["components"]}
    OAS30Validator(root, format_checker=oas30_format_checker).validate(value)


def describe(e):
    # openapi-core wraps the schema errors; show the innermost ones.
    inner = getattr(e, "schema_errors", None) or getattr(getattr(e, "__cause__", None), "schema_errors", None)
    if inner:
        return f"{e}: " + "; ".join(f"{'/'.join(map(str, x.path))}: {x.message}" for x in inner)
    cause = e.__cause__
    return f"{type(e).__name__}: {e}" + (f" ({describe(cause)})" if cause is not None else "")


for line in sys.stdin:
    try:
        msg = json.loads(line)
        if "response" in msg:
            check_response(msg["response"])
        else:
            check_schema(msg["schema"], msg["value"])
        out = "ok"
    except Exception as e:  # every failure is an answer, never a crash
        out = "error: " + describe(e).replace("\n", " ")[:2000]
    sys.stdout.write(out + "\n")
    sys.stdout.flush()
