"""An independent Zenoh client of the cell, written from docs/protocol.md only.

Usage: python protocol_client.py ENDPOINT CELL
Lists parts, fetches one, requests grasps, sends a malformed request, and
lists liveliness tokens. Exits non-zero on any deviation from the contract.
"""
import json
import sys
import time

import zenoh


def one(replies, what):
    replies = list(replies)
    assert replies, f"no reply for {what}"
    return replies[0]


def main():
    endpoint, cell = sys.argv[1], sys.argv[2]
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    root = f"rfa/v1/{cell}"
    with zenoh.open(conf) as s:
        # The cell may still be starting: wait (up to 15 s) for all tokens.
        deadline = time.time() + 15
        while True:
            tokens = [str(r.ok.key_expr) for r in s.liveliness().get(f"{root}/alive/**") if r.ok]
            services = sorted({t.split("/")[4] for t in tokens})
            if len(services) >= 5 or time.time() > deadline:
                break
            time.sleep(0.1)
        print("alive:", services)
        assert set(services) >= {"geometry", "grasp-solver", "cell-sim", "sequencer", "monitor"}, services

        parts = json.loads(one(s.get(f"{root}/geometry/parts"), "parts").ok.payload.to_bytes())
        ids = [p["id"] for p in parts["parts"]]
        print("parts:", ids)
        assert "plate" in ids

        part = json.loads(one(s.get(f"{root}/geometry/part/plate"), "part").ok.payload.to_bytes())
        assert part["loops"][0]["kind"] == "outer" and part["thickness_mm"] > 0

        r = one(s.get(f"{root}/grasp/solve", payload=json.dumps({"part": "plate", "spacing_mm": 2.0})), "solve")
        assert r.ok is not None, r.err.payload.to_string()
        grasps = json.loads(r.ok.payload.to_bytes())["grasps"]
        best = grasps[0]
        print("best grasp: perimeter %.1f mm, fingers at %s" % (best["perimeter_mm"], [f["centre_mm"] for f in best["fingers"]]))
        assert best["rank"] == 1 and len(best["fingers"]) == 3

        bad = one(s.get(f"{root}/grasp/solve", payload=b"{oops"), "malformed solve")
        assert bad.err is not None, "a malformed request must get an error reply"
        err = json.loads(bad.err.payload.to_bytes())
        assert err["kind"] == "bad-request", err
        print("malformed request ->", err["message"][:80])
    print("protocol client: ok")


if __name__ == "__main__":
    main()
