"""Site messages, the spool and the combiner, without a broker."""

from __future__ import annotations

import json

import pytest

from app.core.site import messages as msg
from app.core.site.sitemap import SiteMap
from app.core.site.spool import Spool


def passes(roller, seq, cells, session="s1", frame="site", v=1):
    ix, iy = zip(*cells)
    return msg.topic("mat", roller, "passes"), msg.encode(
        "passes", roller, session, seq=seq, frame=frame, c=0.1, t=0.0, **msg.encode_cells(ix, iy)
    ).replace(b'"v":1', f'"v":{v}'.encode())


def test_topics_and_names():
    assert msg.topic("North lot", "R-1", "passes") == "rollerpath/North lot/R-1/passes"
    assert msg.site_filter("mat") == "rollerpath/mat/+/+"
    for bad in ("a+b", "a#", "a/b"):
        with pytest.raises(msg.SiteError, match="wildcards"):
            msg.check_name(bad, "site")
    with pytest.raises(msg.SiteError, match="1 to 64"):
        msg.check_name("", "roller")


def test_combined_count_adds_rollers_and_ignores_repeats():
    site = SiteMap("mat")
    assert site.handle(*passes("A", 1, [(10, 20), (11, 20)])) == "ok"
    assert site.handle(*passes("A", 2, [(10, 20)])) == "ok"
    assert site.handle(*passes("B", 1, [(10, 20)])) == "ok"
    assert site.handle(*passes("A", 2, [(10, 20)])) == "duplicate"  # sent twice: counted once
    grid = site.grid()
    assert grid.count_at(1.0, 2.0) == 3 and grid.count_at(1.1, 2.0) == 1
    # a roller without a georeference is kept apart, never in the count
    assert site.handle(*passes("C", 1, [(10, 20)], frame="local")) == "ok"
    assert site.grid().count_at(1.0, 2.0) == 3
    rows = {r["roller"]: r for r in site.snapshot()}
    assert not rows["C"]["in_count"] and "no georeference" in rows["C"]["apart"]
    assert rows["A"]["colour"] != rows["B"]["colour"]
    assert site.local_grid("C").count_at(1.0, 2.0) == 1


def test_complete_needs_every_pass_up_to_the_last_sequence_number():
    site = SiteMap("mat")
    site.handle(*passes("A", 2, [(1, 1)]))
    status = msg.encode("status", "A", "s1", state="finished", last_seq=2, t=0.0)
    site.handle(msg.topic("mat", "A", "status"), status)
    assert not site.complete  # seq 1 is missing
    site.handle(*passes("A", 1, [(1, 1)]))
    assert site.complete


@pytest.mark.parametrize(
    "payload, words",
    [
        (b"{oops", "not JSON"),
        (b"[1, 2]", "not a JSON object"),
        (b'{"kind": "passes"}', "no format version"),
        (json.dumps({"v": 2, "kind": "passes"}).encode(), "newer than this program's"),
        (
            json.dumps(
                {"v": 1, "kind": "passes", "roller": "A", "session": "s", "seq": "x"}
            ).encode(),
            "whole number",
        ),
    ],
)
def test_bad_payloads_are_named_and_change_nothing(payload, words):
    site = SiteMap("mat")
    site.handle(*passes("A", 1, [(1, 1)]))
    result = site.handle(msg.topic("mat", "A", "passes"), payload)
    assert result.startswith("rejected") and words in result
    assert site.grid().count_at(0.1, 0.1) == 1
    assert any(words in n for n in site.rollers["A"].notes)


def test_spool_keeps_order_and_ignores_a_stored_sequence_number(tmp_path):
    spool = Spool(tmp_path / "s.sqlite")
    assert spool.add("s1", 1, "t", b"one")
    assert spool.add("s1", 2, "t", b"two")
    assert not spool.add("s1", 1, "t", b"again")  # a resumed session regenerates it
    assert spool.add("s1", None, "t/status", b"done", retain=True)
    rows = spool.unsent()
    assert [r.payload for r in rows] == [b"one", b"two", b"done"] and rows[2].retain
    spool.mark_sent([rows[0].id])
    assert spool.pending() == 2 and spool.max_seq("s1") == 2
    spool.close()
    again = Spool(tmp_path / "s.sqlite")  # after a crash: what was not sent is still there
    assert [r.payload for r in again.unsent()] == [b"two", b"done"]
    again.close()


def test_a_lasting_gap_is_asked_for_once_it_is_old_enough():
    site = SiteMap("mat")
    site.handle(*passes("A", 5, [(1, 1)]), now=100.0)  # 1..4 missed (a late start)
    assert site.gaps(now=100.5) == []  # they may still be on their way
    assert site.gaps(now=102.5) == [("A", "s1", 1, 4)]
    assert site.gaps(now=103.0) == []  # asked: not again at once
    for seq in range(1, 5):
        site.handle(*passes("A", seq, [(1, 1)]))
    assert site.gaps(now=110.0) == [] and site.grid().count_at(0.1, 0.1) == 5
