"""Helpers of the viewer tests: the demo rig on free loopback ports, and a Rerun file read back by entity."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from tests.conftest import REPO_ROOT, free_port


def loopback_rig(tmp_path: Path) -> Path:
    """deploy/demo.toml with its two listen ports moved to free ones and a rig name of its own."""
    fport, mport = free_port(), free_port()
    text = (REPO_ROOT / "deploy" / "demo.toml").read_text()
    text = text.replace("7447", str(fport)).replace("7448", str(mport)).replace('name = "demo"', f'name = "v{fport}"')
    path = tmp_path / "rig.toml"
    path.write_text(text)
    return path


def read_rrd(path: Path) -> dict[str, list[dict]]:
    """Every row of a Rerun file, by entity path: ``{"/forces/fingertip": [{"time": ns, "Scalars:scalars":
    [...]}, ...]}`` (static rows have no time; timestamps as int ns), in file order."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    rows: dict[str, list[dict]] = defaultdict(list)
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        table = {}
        for name, column in zip(batch.schema.names, batch.columns, strict=True):
            if pa.types.is_timestamp(column.type) or pa.types.is_duration(column.type):
                column = column.cast(pa.int64())  # ns, as the viewer logged them
            table[name] = column.to_pylist()
        names = [n for n in table if n != "rerun.controls.RowId"]
        for i in range(chunk.num_rows):
            rows[chunk.entity_path].append({n: table[n][i] for n in names})
    return dict(rows)
