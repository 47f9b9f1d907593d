"""The smoke tables' comparison of tests/bit_identity.py on hand-made tables: what it reads as
identical, as declared and as a mismatch."""
from tests.bit_identity import compare_table, read_table, table_text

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
