"""Built-in readers; importing this package registers them all."""

from backend.ingest.readers import (  # noqa: F401
    c3d,
    fit,
    goldencheetah,
    headunit_csv,
    imu,
    pose,
    powertap,
    spike2,
    srm,
    startlab_csv,
    tcx,
    trc,
)
