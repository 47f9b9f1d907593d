"""The smoke tables' comparison of tests/bit_identity.py on hand-made tables: what it reads as
identical, as declared and as a mismatch."""
import hashlib

import pytest

from tests import bit_identity
from tests.bit_identity import check_smoke, compare_table, read_table, table_text

HEADER = ["task", "variant", "mean"]
ROWS = [["Hopper-v5", "td3", "600"], ["Hopper-v5", "ebp", "2300"]]
OLD = (HEADER, ROWS)
KEYED = "gym_results_vs_paper.csv"  # keyed by task, step, variant


def table(header, rows):
    return (["task", "step", "variant", *header[2:]],
            [[r[0], "200000", *r[1:]] for r in rows])


def test_an_added_column_is_declared_only_where_the_changes_name_it():
    old = table(HEADER, ROWS)
    new = table([*HEADER, "welch_p"], [[*r, "0.5"] for r in ROWS])
    declared, bad = compare_table(KEYED, old, new, {"columns": {"welch_p": "commit abc"}})
    assert bad == [] and declared == [f"{KEYED}: column welch_p added (commit abc)"]
    declared, bad = compare_table(KEYED, old, new, {})
    assert declared == [] and bad == [f"{KEYED}: column welch_p added"]


def test_a_changed_cell_is_a_mismatch_unless_declared_by_row_and_column():
    old = table(HEADER, ROWS)
    new = table(HEADER, [ROWS[0], ["Hopper-v5", "ebp", "2301"]])
    declared, bad = compare_table(KEYED, old, new, {})
    assert bad == [f"{KEYED}: row Hopper-v5/200000/ebp, column mean: '2300' -> '2301'"]
    why = {"cells": {("Hopper-v5/200000/ebp", "mean"): "on purpose"}}
    declared, bad = compare_table(KEYED, old, new, why)
    assert bad == [] and len(declared) == 1 and declared[0].endswith("(on purpose)")


def test_added_gone_reordered_and_twice_seen_rows():
    old = table(HEADER, ROWS)
    added = table(HEADER, [*ROWS, ["Ant-v5", "td3", "900"]])
    assert compare_table(KEYED, old, added, {"rows": {"Ant-v5/200000/td3": "new task"}}) == (
        [f"{KEYED}: row Ant-v5/200000/td3 added (new task)"], [])
    gone = table(HEADER, ROWS[:1])
    assert compare_table(KEYED, old, gone, {})[1] == [f"{KEYED}: row Hopper-v5/200000/ebp is gone"]
    swapped = table(HEADER, ROWS[::-1])
    assert compare_table(KEYED, old, swapped, {})[1] == [
        f"{KEYED}: the rows both tables have are in another order"]
    twice = table(HEADER, [*ROWS, ROWS[1]])
    assert compare_table(KEYED, old, twice, {})[1] == [
        f"{KEYED}: row Hopper-v5/200000/ebp is there more than once"]


def test_a_gone_column_and_a_table_without_keys_are_mismatches():
    old = table(HEADER, ROWS)
    narrow = (old[0][:-1], [r[:-1] for r in old[1]])
    assert compare_table(KEYED, old, narrow, {})[1] == [f"{KEYED}: column mean is gone"]
    assert "no key columns" in compare_table("unknown.csv", OLD, OLD, {})[1][0]


def test_the_time_columns_are_left_out_of_what_is_compared(tmp_path):
    path = tmp_path / "qcvae_mechanism.csv"
    path.write_text("task,ms_per_update,q_gap\nHopper-v5,8.09,0.1\n")
    assert read_table(path) == (["task", "q_gap"], [["Hopper-v5", "0.1"]])
    assert table_text(*read_table(path)) == "task,q_gap\nHopper-v5,0.1\n"


def test_a_column_declared_for_every_row_covers_each_row_of_it_and_no_other_column():
    old = table([*HEADER, "rule"], [[*r, "old"] for r in ROWS])
    new = table([*HEADER, "rule"], [[*ROWS[0][:2], "601", "new"], [*ROWS[1], "new"]])
    declared, bad = compare_table(KEYED, old, new, {"cells": {("*", "rule"): "reworded"}})
    assert len(declared) == 2 and all(line.endswith("(reworded)") for line in declared)
    assert bad == [f"{KEYED}: row Hopper-v5/200000/td3, column mean: '600' -> '601'"]


def test_columns_in_another_order_a_declaration_never_seen_and_a_key_on_one_side_are_mismatches():
    old = table([*HEADER, "std"], [[*r, "1"] for r in ROWS])
    swapped = (["task", "step", "variant", "std", "mean"], [[*r[:3], r[4], r[3]] for r in old[1]])
    assert compare_table(KEYED, old, swapped, {})[1] == [
        f"{KEYED}: the columns both tables have are in another order"]
    assert compare_table(KEYED, old, old, {"columns": {"welch_p": "x"}})[1] == [
        f"{KEYED}: declared but not seen: column welch_p"]
    no_step = (["task", "variant", "mean", "std"], [[r[0], *r[2:]] for r in old[1]])
    bad = compare_table(KEYED, old, no_step, {})[1]
    assert bad[0] == f"{KEYED}: column step is gone" and "no key columns" in bad[-1]
    empty = (["task", "step", "variant", "mean", "std"], [])
    assert compare_table(KEYED, empty, empty, {}) == ([], [])
    assert compare_table(KEYED, empty, old, {})[1] == [
        f"{KEYED}: row Hopper-v5/200000/td3 added", f"{KEYED}: row Hopper-v5/200000/ebp added"]


def test_a_row_with_another_number_of_fields_than_its_header_is_refused(tmp_path):
    path = tmp_path / "t.csv"
    for text in ("a,b\n1\n", "a,b\n1,2,3\n", "a,b\n1,2\n\n"):
        path.write_text(text)
        with pytest.raises(ValueError, match="line [23] has [013] fields, its header 2"):
            read_table(path)
    path.write_text("")
    assert read_table(path) == ([], []) and table_text(*read_table(path)) == ""


def test_check_smoke_reads_tables_made_gone_new_and_an_edited_baseline(tmp_path, monkeypatch, capsys):
    baseline, results = tmp_path / "baseline", tmp_path / "results"
    for folder in (baseline / "tables", results / "tables"):
        folder.mkdir(parents=True)
    text = "task,step,variant,mean\nHopper-v5,200000,td3,600\n"
    (baseline / "tables" / "gym_results_vs_paper.csv").write_text(text)
    recorded = {"tables/gym_results_vs_paper.csv": hashlib.sha256(text.encode()).hexdigest()}
    monkeypatch.setattr(bit_identity, "SMOKE_BASELINE", baseline)
    monkeypatch.setattr(bit_identity, "SMOKE_CHANGES", {"settings.csv": {"table": "new"}})
    (results / "tables" / "gym_results_vs_paper.csv").write_text(text)
    (results / "tables" / "x_runtime.csv").write_text("wall_s\n1\n")  # wall clock: not read
    assert check_smoke(results, recorded) == 0
    (results / "tables" / "settings.csv").write_text("variant,hyperparameter\n")  # declared
    (results / "tables" / "claims.csv").write_text("id\n")  # new, undeclared
    assert check_smoke(results, recorded) == 1
    assert "MISMATCH tables/claims.csv: a table the baseline has not" in capsys.readouterr().out
    (results / "tables" / "gym_results_vs_paper.csv").unlink()
    assert check_smoke(results, recorded) == 2  # claims, and the compared table gone
    (results / "tables" / "gym_results_vs_paper.csv").write_text(text)
    (baseline / "tables" / "gym_results_vs_paper.csv").write_text(text.replace("600", "601"))
    with pytest.raises(SystemExit, match="was edited"):
        check_smoke(results, recorded)
