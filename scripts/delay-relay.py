#!/usr/bin/env python3
"""A TCP relay that holds every chunk it forwards for a fixed time, in both directions.

scripts/bench-link.sh uses it for the link's delay on kernels without `tc netem`:

    delay-relay.py LISTEN_HOST:PORT TARGET_HOST:PORT DELAY_MS

Bytes keep their order; each direction of each connection has its own queue. This delays a byte
stream, not packets: TCP between the relay and either end sees the short round trip of its own
hop, so its congestion control and loss recovery run faster than across a real 2 x DELAY link.
"""

import asyncio
import sys
import time


async def pump(reader: asyncio.StreamReader, writer: asyncio.StreamWriter, delay: float) -> None:
    queue: asyncio.Queue = asyncio.Queue()

    async def deliver() -> None:
        while True:
            due, data = await queue.get()
            if data is None:
                break
            wait = due - time.monotonic()
            if wait > 0:
                await asyncio.sleep(wait)
            writer.write(data)
            await writer.drain()
        writer.close()

    task = asyncio.create_task(deliver())
    try:
        while data := await reader.read(65536):
            queue.put_nowait((time.monotonic() + delay, data))
    except ConnectionError:
        pass
    queue.put_nowait((0.0, None))
    try:
        await task
    except ConnectionError:
        pass


async def main() -> None:
    listen, target, delay_ms = sys.argv[1], sys.argv[2], float(sys.argv[3])
    lhost, lport = listen.rsplit(":", 1)
    thost, tport = target.rsplit(":", 1)
    delay = delay_ms / 1000.0

    async def handle(r: asyncio.StreamReader, w: asyncio.StreamWriter) -> None:
        try:
            tr, tw = await asyncio.open_connection(thost, int(tport))
        except OSError as e:
            print(f"delay-relay: {target}: {e}", file=sys.stderr)
            w.close()
            return
        await asyncio.gather(pump(r, tw, delay), pump(tr, w, delay))

    server = await asyncio.start_server(handle, lhost, int(lport))
    async with server:
        await server.serve_forever()


if __name__ == "__main__":
    try:
        asyncio.run(main())
    except KeyboardInterrupt:
        pass
