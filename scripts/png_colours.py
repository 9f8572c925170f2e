#!/usr/bin/env python3
"""Prints the number of distinct colours in a PNG (8-bit grey, RGB, grey+alpha or RGBA, not
interlaced): the check web_check.sh runs on its screenshots. Python's standard library only, so
the check needs no ImageMagick. Exits 2 with a message naming the file on anything else."""
import struct
import sys
import zlib

CHANNELS = {0: 1, 2: 3, 4: 2, 6: 4}


def paeth(a, b, c):
    p = a + b - c
    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
    if pa <= pb and pa <= pc:
        return a
    return b if pb <= pc else c


def unfilter(kind, line, prev, bpp):
    out = bytearray(line)
    if kind == 0:
        return out
    for i in range(len(out)):
        a = out[i - bpp] if i >= bpp else 0
        b = prev[i]
        c = prev[i - bpp] if i >= bpp else 0
        if kind == 1:
            out[i] = (out[i] + a) & 255
        elif kind == 2:
            out[i] = (out[i] + b) & 255
        elif kind == 3:
            out[i] = (out[i] + (a + b) // 2) & 255
        elif kind == 4:
            out[i] = (out[i] + paeth(a, b, c)) & 255
        else:
            raise ValueError(f"unknown row filter {kind}")
    return out


def read_chunks(data):
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError("not a PNG (bad signature)")
    pos, header, idat = 8, None, []
    while pos + 8 <= len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"IEND":
            break
        pos += 12 + length
    if header is None:
        raise ValueError("no IHDR chunk")
    return header, b"".join(idat)


def count_colours(data):
    (width, height, depth, colour, _, _, interlace), idat = read_chunks(data)
    if depth != 8 or colour not in CHANNELS or interlace:
        raise ValueError(f"unsupported layout (depth {depth}, colour type {colour}, interlace {interlace})")
    bpp = CHANNELS[colour]
    raw = zlib.decompress(idat)
    stride = width * bpp
    if len(raw) < height * (stride + 1):
        raise ValueError("image data shorter than the header says")
    prev, seen = bytearray(stride), set()
    for y in range(height):
        start = y * (stride + 1)
        row = unfilter(raw[start], raw[start + 1:start + 1 + stride], prev, bpp)
        seen.update(bytes(row[x:x + bpp]) for x in range(0, stride, bpp))
        prev = row
    return len(seen)


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: png_colours.py FILE.png")
    path = sys.argv[1]
    try:
        with open(path, "rb") as f:
            print(count_colours(f.read()))
    except (OSError, ValueError, zlib.error) as e:
        print(f"png_colours: {path}: {e}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
