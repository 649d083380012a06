#!/usr/bin/env python3
"""Where a process's resident memory is, from /proc/PID/smaps dumps (bench/service/run.sh
SMAPS_DIR=DIR): RSS summed per kind of mapping, before and after, and the largest changes.

    bench/service/smaps.py DIR/before.smaps DIR/after.smaps
Kinds: [heap] (glibc's main arena), anonymous mappings of 64 MiB reservations (glibc's other
arenas: 'arena'), anonymous mappings with a guard page before them (thread stacks: 'stack'),
other anonymous mappings, and file mappings by file name.
"""
import re
import sys


def parse(path):
    maps = []
    cur = None
    for line in open(path):
        m = re.match(r'^([0-9a-f]+)-([0-9a-f]+) (\S+) \S+ \S+ \d+\s*(.*)$', line)
        if m:
            cur = {'start': int(m.group(1), 16), 'end': int(m.group(2), 16), 'perms': m.group(3),
                   'name': m.group(4).strip(), 'Rss': 0, 'Anonymous': 0}
            maps.append(cur)
            continue
        k = re.match(r'^(\w+):\s+(\d+) kB', line)
        if k and cur is not None:
            cur[k.group(1)] = int(k.group(2))
    return maps


def kinds(maps):
    out = {}
    for i, m in enumerate(maps):
        size = m['end'] - m['start']
        name = m['name']
        if name == '[heap]':
            kind = 'heap (main arena)'
        elif name.startswith('['):
            kind = name
        elif name:
            kind = 'file ' + name.split('/')[-1]
        else:
            prev = maps[i - 1] if i else None
            guard_before = prev is not None and prev['end'] == m['start'] and prev['perms'].startswith('---')
            nxt = maps[i + 1] if i + 1 < len(maps) else None
            arena_tail = nxt is not None and nxt['start'] == m['end'] and nxt['perms'].startswith('---') \
                and (size + nxt['end'] - nxt['start']) == 64 << 20
            if arena_tail or (size == 64 << 20 and m['perms'].startswith('rw')):
                kind = 'arena (glibc, 64 MiB reservations)'
            elif guard_before and m['perms'].startswith('rw'):
                kind = 'stack (after a guard page)'
            elif m['perms'].startswith('---'):
                kind = 'guard / reserved (---p)'
            else:
                kind = 'other anonymous'
        e = out.setdefault(kind, [0, 0])
        e[0] += m['Rss']
        e[1] += 1
    return out


def main():
    before, after = (kinds(parse(p)) for p in sys.argv[1:3])
    rows = sorted(set(before) | set(after), key=lambda k: -(after.get(k, [0])[0] - before.get(k, [0])[0]))
    tb = sum(v[0] for v in before.values())
    ta = sum(v[0] for v in after.values())
    print(f"{'mapping kind':44} {'before kB':>10} {'after kB':>10} {'change':>8} {'maps':>9}")
    for k in rows:
        b, a = before.get(k, [0, 0]), after.get(k, [0, 0])
        if b[0] == 0 and a[0] == 0:
            continue
        print(f"{k[:44]:44} {b[0]:10d} {a[0]:10d} {a[0] - b[0]:+8d} {b[1]:4d}>{a[1]:<4d}")
    print(f"{'total RSS':44} {tb:10d} {ta:10d} {ta - tb:+8d}")


if __name__ == '__main__':
    main()
