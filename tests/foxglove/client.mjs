// A Foxglove WebSocket client for the live view's tests: the protocol's own JavaScript
// client (@foxglove/ws-protocol) over the `ws` package, under node.
//
//   node client.mjs ws://127.0.0.1:8765 [connect_bound_s]
//
// Connects (trying again until the server listens, at most connect_bound_s), takes the
// server's channels, subscribes to every one, and collects each message until the server
// closes the connection. Then prints one JSON object on stdout:
//   {"server": serverInfo, "channels": [advertised channels],
//    "messages": [{"topic", "logTime" (ns, a string), "body" (the parsed JSON)}]}
// Exit status: 0 when the server closed the connection after a session, 1 otherwise.
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;
// The protocol's subprotocol names: the client's own ("foxglove.websocket.v1") and the one
// foxglove-sdk's server (0.30) accepts, "foxglove.sdk.v1", the same messages under a new
// name; the server picks the one it speaks.
const SUBPROTOCOLS = [FoxgloveClient.SUPPORTED_SUBPROTOCOL, "foxglove.sdk.v1"];

const url = process.argv[2];
const connectBoundMs = Number(process.argv[3] ?? "30") * 1000;
const started = Date.now();
const decoder = new TextDecoder();

const result = { server: null, channels: [], messages: [] };
const topicOf = new Map(); // subscription id -> topic

function connect() {
  const ws = new WebSocket(url, SUBPROTOCOLS);
  let opened = false;
  const client = new FoxgloveClient({ ws });
  client.on("open", () => {
    opened = true;
  });
  client.on("serverInfo", (info) => {
    result.server = info;
  });
  client.on("advertise", (channels) => {
    for (const channel of channels) {
      result.channels.push(channel);
      topicOf.set(client.subscribe(channel.id), channel.topic);
    }
    process.stderr.write(`client: subscribed to ${channels.length} channel(s)\n`);
  });
  client.on("message", ({ subscriptionId, timestamp, data }) => {
    const text = decoder.decode(data);
    result.messages.push({
      topic: topicOf.get(subscriptionId),
      logTime: timestamp.toString(),
      body: JSON.parse(text),
    });
  });
  client.on("error", () => {});
  client.on("close", () => {
    if (!opened) {
      if (Date.now() - started > connectBoundMs) {
        process.stderr.write(`client: no server at ${url} within the bound\n`);
        process.exit(1);
      }
      setTimeout(connect, 100);
      return;
    }
    // (exit once written: a pipe takes a large write asynchronously)
    process.stdout.write(JSON.stringify(result), () => process.exit(result.server === null ? 1 : 0));
  });
}

connect();
