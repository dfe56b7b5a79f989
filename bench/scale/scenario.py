"""Prints the scaling benchmark's scenario (docs/simulator.md keys).

usage: scenario.py LINES          one session `dive` of LINES lines of 100 m
       scenario.py LINES site     three sessions (pre-a, pre-b 1 m east of it, post) of LINES
                                  lines each: the three-session site with merge and change
"""
import sys

lines = int(sys.argv[1])
site = len(sys.argv) > 2 and sys.argv[2] == "site"
features = open(__file__.replace("scenario.py", "site.toml")).read()


def session(name, epoch, start_s, east_m):
    return f'''
[[sessions]]
name = "{name}"
epoch = "{epoch}"
start_time_s = {start_s:.1f}
ping_rate_hz = 5.0
usbl = true
lbl = false
[sessions.pattern]
center_north_m = 0.0
center_east_m = {east_m:.1f}
line_heading_deg = 0.0
line_length_m = 100.0
line_spacing_m = 2.0
lines = {lines}
cross_lines = 2
altitude_m = 4.0
speed_mps = 0.2
'''


if site:
    what = f"three sessions of {lines} lines of 100 m"
    sessions = (session("pre-a", "pre", 1717236000.0, 0.0)
                + session("pre-b", "pre", 1717322400.0, 1.0)
                + session("post", "post", 1719835200.0, 0.0))
else:
    what = f"one session of {lines} lines of 100 m"
    sessions = session("dive", "pre", 1717236000.0, 0.0)
print(f'''name = "scale"
description = "The demo wreck, {what} (issue 16 scaling benchmark)."
{features}{sessions}''')
