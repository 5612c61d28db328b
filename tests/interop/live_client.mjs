// A viewer of `plant run --live`, on the Foxglove WebSocket protocol's published
// client library (npm @foxglove/ws-protocol, FoxgloveClient) over npm `ws`:
//
//   node live_client.mjs read URL SCHEMA_DIR CARS_MESSAGES
//     connects, checks that the scene channels are advertised with the published
//     schemas (SCHEMA_DIR from foxglove_schemas.mjs), subscribes to the scene and
//     the clock, decodes every message it gets, checks them (a car entity per car
//     as a cube, /scene/cars every 100 ms of sim time in order), and after
//     CARS_MESSAGES /scene/cars messages disconnects, mid-run; exit 0, or 1 with
//     what was wrong.
//
//   node live_client.mjs stall URL
//     connects, subscribes to every channel and never reads again: a viewer that
//     stopped. It runs until killed.
//
// Either retries the connection for 30 s (the run may not listen yet).

import { readFileSync } from "node:fs";
import { join } from "node:path";
// The package is CommonJS to Node: its exports come as the default import.
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;
const [mode, url, ...rest] = process.argv.slice(2);
if (!["read", "stall"].includes(mode) || !url) {
    console.error("usage: node live_client.mjs read URL SCHEMA_DIR CARS_MESSAGES | stall URL");
    process.exit(2);
}

function fail(why) {
    console.error(`live client: FAILED: ${why}`);
    process.exit(1);
}

// The client is made with the socket, before it opens, so that it sees the
// server's first message; a refused connection is tried again.
function connect(start, deadline = Date.now() + 30_000) {
    const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
    const client = new FoxgloveClient({ ws });
    const state = { opened: false };
    client.on("open", () => {
        state.opened = true;
    });
    client.on("error", (e) => {
        if (state.opened) {
            fail(`connection error: ${e.message ?? e}`);
        }
        ws.removeAllListeners?.();
        if (Date.now() > deadline) {
            fail(`cannot connect to ${url} in 30 s`);
        }
        setTimeout(() => connect(start, deadline), 200);
    });
    start(client, ws, state);
}

const decoder = new TextDecoder();

function stall(client, ws) {
    client.on("advertise", (channels) => {
        for (const c of channels) {
            client.subscribe(c.id);
        }
        // Stop reading: the server's writes to us back up, then its queue for us.
        setTimeout(() => ws._socket.pause(), 50);
        console.log(`live client: stalled after subscribing to ${channels.length} channels`);
    });
}

function read(client, ws, state) {
    const [schemaDir, want] = [rest[0], Number(rest[1])];
    if (!schemaDir || !(want > 0)) {
        fail("read needs SCHEMA_DIR and CARS_MESSAGES");
    }
    const published = JSON.parse(
        readFileSync(join(schemaDir, "foxglove.SceneUpdate.json"), "utf8"),
    );
    const byId = new Map();
    const counts = new Map();
    let serverName = null;
    let lastCarsNs = null;
    let cars = 0;
    let carEntities = 0;
    client.on("serverInfo", (info) => {
        serverName = info.name;
    });
    client.on("status", (s) => fail(`server status ${s.level}: ${s.message}`));
    client.on("advertise", (channels) => {
        const wanted = ["/scene/road", "/scene/signals", "/scene/cars", "/clock"];
        for (const topic of wanted) {
            const c = channels.find((c) => c.topic === topic);
            if (!c) {
                fail(`${topic} not advertised`);
            }
            if (topic.startsWith("/scene/")) {
                if (c.schemaName !== "foxglove.SceneUpdate" || c.encoding !== "json") {
                    fail(`${topic}: schema ${c.schemaName}, encoding ${c.encoding}`);
                }
                const schema = JSON.parse(c.schema);
                if (JSON.stringify(schema) !== JSON.stringify(published)) {
                    fail(`${topic}: the advertised schema is not the published foxglove.SceneUpdate`);
                }
            }
            byId.set(client.subscribe(c.id), topic);
        }
    });
    client.on("message", ({ subscriptionId, timestamp, data }) => {
        const topic = byId.get(subscriptionId);
        if (!topic) {
            fail(`a message for subscription ${subscriptionId}, which is not ours`);
        }
        counts.set(topic, (counts.get(topic) ?? 0) + 1);
        const text = decoder.decode(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
        const msg = JSON.parse(text);
        if (topic !== "/scene/cars") {
            return;
        }
        const ns = BigInt(timestamp);
        if (lastCarsNs !== null && ns - lastCarsNs !== 100_000_000n) {
            fail(`/scene/cars at ${ns} ns after ${lastCarsNs} ns: not every 100 ms`);
        }
        lastCarsNs = ns;
        for (const e of msg.entities) {
            if (!/^car\/\d+$/.test(e.id) || e.cubes.length !== 1 || e.frame_id !== "road") {
                fail(`a car entity that is not one: ${JSON.stringify(e).slice(0, 200)}`);
            }
            const size = e.cubes[0].size;
            if (!(size.x > 2 && size.y > 1)) {
                fail(`car ${e.id} of size ${JSON.stringify(size)}`);
            }
            carEntities += 1;
        }
        cars += 1;
        if (cars === want) {
            if (!(carEntities > 0) || !counts.get("/clock") || !counts.get("/scene/road")) {
                fail(`got ${JSON.stringify([...counts])} with ${carEntities} cars`);
            }
            console.log(
                `live client: ${serverName}: ${cars} /scene/cars messages (${carEntities} cars, ` +
                    `up to ${Number(lastCarsNs) / 1e9} s of sim time), ` +
                    `${counts.get("/clock")} /clock, ${counts.get("/scene/road")} /scene/road, ` +
                    `${counts.get("/scene/signals") ?? 0} /scene/signals; disconnecting mid-run`,
            );
            client.close();
            process.exit(0);
        }
    });
    ws.on("close", () => {
        if (state.opened) {
            fail(`the server closed the connection after ${cars} /scene/cars messages`);
        }
    });
}

connect(mode === "stall" ? stall : read);
setTimeout(() => {
    if (mode === "read") {
        fail("no end in 90 s");
    }
}, 90_000);
