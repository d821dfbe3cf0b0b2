"""The HTTP API against its own OpenAPI schema, by schemathesis: generated requests to every endpoint (valid and
not), answered without a server error, with the status codes, content types and bodies the schema documents,
and schema-violating requests refused.

One check is left out: that every schema-valid request is accepted. A call can be valid by the schema and still
refused for the scene or the robot's state (an object this scene lacks, a lift before a grasp): those are the
documented 400/409 answers, which no schema of the request can foresee."""

from __future__ import annotations

import shutil
import tempfile

import pytest

schemathesis = pytest.importorskip("schemathesis")
from hypothesis import HealthCheck, settings  # noqa: E402  (schemathesis brings hypothesis)
from schemathesis.specs.openapi.checks import positive_data_acceptance  # noqa: E402

from skills_api.server import create_app  # noqa: E402
from skills_api.session import Session, SessionConfig  # noqa: E402

TOKEN = "schema-token"
RECORDINGS = tempfile.mkdtemp(prefix="steer-schema-rec-")


def _session() -> Session:
    """Built on the first request that needs the robot (the schema is read at import, before any test)."""
    # short calls: a generated request that happens to be a valid robot call runs 20 steps, not a whole grasp
    return Session(SessionConfig(backend="reference", max_steps_per_call=20, max_total_steps=400))


schema = schemathesis.openapi.from_asgi(
    "/openapi.json", create_app(_session, token=TOKEN, record_dir=RECORDINGS)
)


@pytest.fixture(scope="module", autouse=True)
def _clean_recordings():
    yield
    shutil.rmtree(RECORDINGS, ignore_errors=True)


#: Left to test_server's explicit cases: a valid request walks the real quadruped for up to 10,000 steps.
WALK = "/locomotion/walk_forward"


@schema.exclude(path=WALK).parametrize()
@settings(max_examples=12, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
def test_every_endpoint_answers_as_its_schema_says(case) -> None:
    case.call_and_validate(
        headers={"Authorization": f"Bearer {TOKEN}"}, excluded_checks=[positive_data_acceptance], timeout=300
    )


def test_the_schemas_suite_names_are_the_locomotion_suites() -> None:
    from typing import get_args

    from skills_api.locomotion import LOCOMOTION_SUITES
    from skills_api.server import SuiteName

    assert get_args(SuiteName) == LOCOMOTION_SUITES
