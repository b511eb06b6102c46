"""A dashboard's use of the Python client generated from openapi.yaml by
openapi-python-client: submit a job, poll it to its end, fetch its racing
line. Prints one JSON line with what it saw, for tests/clients.rs to check.

usage: use_client.py BASE_URL GENERATED_DIR
"""

import json
import sys
import time

base_url, generated = sys.argv[1], sys.argv[2]
sys.path.insert(0, generated)

from raceline_client import Client  # noqa: E402
from raceline_client.api.default import get_job, get_raceline, submit_job  # noqa: E402
from raceline_client.models import (  # noqa: E402
    Job,
    JobAccepted,
    JobRequest,
    JobStatus,
    OptimizeOptions,
    OptimizeOptionsAcquisition,
    OptimizeOptionsMethod,
    RacingLine,
)

client = Client(base_url=base_url, raise_on_unexpected_status=True, timeout=60.0)
request = JobRequest(
    track="UCB",
    vehicle="f110",
    options=OptimizeOptions(
        method=OptimizeOptionsMethod.BO,
        acquisition=OptimizeOptionsAcquisition.RANDOM,
        initial=3,
        iterations=5,
        seed=int(sys.argv[3]) if len(sys.argv) > 3 else 1,
        fine_points=200,
    ),
)
accepted = submit_job.sync(client=client, body=request)
assert isinstance(accepted, JobAccepted), accepted
job_id = str(accepted.id)

deadline = time.monotonic() + 120
polls = 0
while True:
    job = get_job.sync(client=client, id=accepted.id)
    assert isinstance(job, Job), job
    polls += 1
    if job.status in (JobStatus.DONE, JobStatus.FAILED, JobStatus.CANCELLED):
        break
    assert time.monotonic() < deadline, "the job did not end in time"
    time.sleep(0.05)

line = get_raceline.sync(client=client, id=accepted.id)
assert isinstance(line, RacingLine), line
print(
    json.dumps(
        {
            "id": job_id,
            "status": job.status.value,
            "polls": polls,
            "lap_time_s": job.result.lap_time_s,
            "fine_lap_time_s": job.result.lap_time_fine_s,
            "w": job.result.w,
            "line_lap_time_s": line.lap_time_s,
            "line_points": len(line.points),
            "first_speed_mps": line.points[0].speed_mps,
        }
    )
)
