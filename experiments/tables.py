"""Tables of results: the case summaries as the commands print them, and
the rows of a sweep or study as Parquet and CSV files."""

import csv
import io
import json

from coopdrake.experiments.outputs import atomic_write, write_text


def format_welded_table(cases: list[dict]) -> str:
    """Per arm: desired and measured f_z and t_x at rest (N, N·m, on the
    object at the grasp, in O); per case |G h - h_o|, the object position
    error (m), the real-time factor and the verdict."""
    lines = [
        "case                          arm   f_z des  f_z meas  t_x des  t_x meas"
        "  |Gh-h_o|   pos err (m)  RTF   passed"
    ]
    for case in cases:
        for index, arm in enumerate(case["arms"]):
            first = index == 0
            lines.append(
                f"{case['name'] if first else '':<29} {arm['name']:<5}"
                f" {arm['desired'][2]:>8.3f} {arm['measured'][2]:>9.3f}"
                f" {arm['desired'][3]:>8.3f} {arm['measured'][3]:>9.3f}"
                + (
                    f"  {case['max_grasp_residual']:>8.1e}"
                    f"   {case['object_position_error_m']:>10.2e}"
                    f"  {case['real_time_factor']:>4.2f}"
                    f"  {'yes' if case['passed'] else 'NO'}"
                    if first
                    else ""
                )
            )
    return "\n".join(lines)


def format_contact_table(cases: list[dict]) -> str:
    """Per contact: allocated and measured normal force at rest (N), the
    largest friction usage and slip; per case the squeeze (N), the
    real-time factor and the verdict."""
    lines = [
        "case              contact  f_n alloc  f_n meas  max usage  max slip (mm)"
        "  squeeze (N)  RTF   passed"
    ]
    for case in cases:
        for index, contact in enumerate(case["contacts"]):
            first = index == 0
            usage = contact["max_friction_usage"]
            lines.append(
                f"{case['name'] if first else '':<17} {index + 1:>7}"
                f" {contact['desired_normal_N']:>10.2f}"
                f" {contact['measured_normal_N']:>9.2f}"
                f" {'-' if usage is None else f'{usage:.2f}':>10}"
                f" {1000 * contact['max_slip_m']:>14.2f}"
                + (
                    f"  {case['squeeze_N']:>11.2f}  {case['real_time_factor']:>4.2f}"
                    f"  {'yes' if case['passed'] else 'NO'}"
                    if first
                    else ""
                )
            )
    return "\n".join(lines)


def write_tables(rows: list[dict], out_dir, *, name: str = "results") -> None:
    """<name>.parquet and <name>.csv of ``rows`` (lists and mappings as JSON
    text in the CSV; in the Parquet file too where the column's values are
    of mixed types)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns = list(rows[0]) if rows else ["case_id", "passed", "wall_seconds", "error"]
    try:
        table = (
            pa.Table.from_pylist(rows) if rows else pa.table({c: [] for c in columns})
        )
    except (pa.ArrowInvalid, pa.ArrowTypeError):  # values of mixed types
        table = pa.Table.from_pylist(
            [
                {k: json.dumps(v) if isinstance(v, list) else v for k, v in r.items()}
                for r in rows
            ]
        )
    atomic_write(out_dir / f"{name}.parquet", lambda path: pq.write_table(table, path))
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=columns)
    writer.writeheader()
    for row in rows:
        writer.writerow(
            {
                k: json.dumps(v) if isinstance(v, list | dict) else v
                for k, v in row.items()
            }
        )
    write_text(out_dir / f"{name}.csv", text.getvalue())
