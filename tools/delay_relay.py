#!/usr/bin/env python3
"""A TCP relay that adds a fixed one-way delay in each direction (this kernel has no netem).

    python3 tools/delay_relay.py --listen 127.0.0.1:17500 --to 127.0.0.1:7447 --delay-ms 2

Every chunk read from one side is written to the other `--delay-ms` after it arrived, in order,
so a link through the relay behaves like a link with that latency (and the same bandwidth).
Used by tools/latency.sh to measure what latency costs a lockstep run.
"""

import argparse
import asyncio
import sys
import time


def hostport(text: str, flag: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        sys.exit(f"{flag} {text!r}: expected HOST:PORT with a port in 1..=65535")
    return host, int(port)


async def pump(reader, writer, delay: float) -> None:
    queue: asyncio.Queue = asyncio.Queue()

    async def read() -> None:
        while True:
            data = await reader.read(65536)
            await queue.put((time.monotonic() + delay, data))
            if not data:
                return

    async def write() -> None:
        while True:
            due, data = await queue.get()
            wait = due - time.monotonic()
            if wait > 0:
                await asyncio.sleep(wait)
            if not data:
                writer.close()
                return
            writer.write(data)
            await writer.drain()

    await asyncio.gather(read(), write(), return_exceptions=True)


async def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--listen", required=True, help="HOST:PORT to accept on")
    ap.add_argument("--to", required=True, help="HOST:PORT to forward to")
    ap.add_argument("--delay-ms", type=float, required=True, help="one-way delay, ms (0..=1000)")
    a = ap.parse_args()
    if not 0 <= a.delay_ms <= 1000:
        sys.exit(f"--delay-ms {a.delay_ms}: must be in 0..=1000")
    lh, lp = hostport(a.listen, "--listen")
    th, tp = hostport(a.to, "--to")
    delay = a.delay_ms / 1000.0

    async def handle(cr, cw) -> None:
        try:
            ur, uw = await asyncio.wait_for(asyncio.open_connection(th, tp), 10)
        except (OSError, asyncio.TimeoutError) as e:
            print(f"delay_relay: cannot reach {a.to}: {e}", file=sys.stderr)
            cw.close()
            return
        await asyncio.gather(pump(cr, uw, delay), pump(ur, cw, delay))

    server = await asyncio.start_server(handle, lh, lp)
    print(f"delay_relay: {a.listen} -> {a.to}, {a.delay_ms} ms each way", flush=True)
    async with server:
        await server.serve_forever()


if __name__ == "__main__":
    try:
        asyncio.run(main())
    except KeyboardInterrupt:
        pass
