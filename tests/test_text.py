"""Plain output for people: nested figures as one aligned table."""

from clue_drake.util.text import figures_table


def test_figures_table_aligns_dotted_names_and_reads_values():
    text = figures_table({"file": "h.json", "rooms_by_type": {"bedroom": 2, "kitchen": 1},
                          "all_rooms_reachable": False, "sizes": [1.5, 2], "seed": None})
    assert text.splitlines() == [
        "file                   h.json",
        "rooms_by_type.bedroom  2",
        "rooms_by_type.kitchen  1",
        "all_rooms_reachable    no",
        "sizes                  1.5, 2",
        "seed                   —",
    ]
