// A small client of the Foxglove WebSocket protocol (subprotocol foxglove.sdk.v1), enough for
// the contibot panel: JSON channels, parameters and JSON services. Text frames carry JSON
// ops; binary frames carry messages (op 1), server time (op 2) and service responses (op 3).

const decoder = new TextDecoder();
const encoder = new TextEncoder();
const CALL_TIMEOUT_MS = 5000;

export class FoxgloveClient {
  // handlers: {onOpen(), onClose(), onParameters(params), onStatus(level, message), onTime(ns)}
  constructor(url, handlers) {
    this.url = url;
    this.handlers = handlers;
    this.wanted = [];            // {suffix, callback}: subscribed when a matching channel appears
    this.channels = new Map();   // channel id -> channel
    this.subscriptions = new Map(); // subscription id -> {channel, callback}
    this.services = new Map();   // name -> service
    this.calls = new Map();      // call id -> {resolve, reject, timer}
    this.nextId = 1;
    this.connect();
  }

  connect() {
    const ws = new WebSocket(this.url, ["foxglove.sdk.v1"]);
    ws.binaryType = "arraybuffer";
    ws.onopen = () => this.handlers.onOpen?.();
    ws.onclose = () => {
      this.channels.clear();
      this.subscriptions.clear();
      this.services.clear();
      this.handlers.onClose?.();
      setTimeout(() => this.connect(), 1000);   // the bridge may restart
    };
    ws.onmessage = (event) => {
      try {
        if (typeof event.data === "string") this.onText(JSON.parse(event.data));
        else this.onBinary(new DataView(event.data));
      } catch (err) {
        this.handlers.onStatus?.(2, `panel: bad message from the bridge: ${err}`);
      }
    };
    this.ws = ws;
  }

  send(op) {
    if (this.ws.readyState === WebSocket.OPEN) this.ws.send(JSON.stringify(op));
  }

  // Calls back with the decoded JSON of every message on the channel whose topic is
  // `suffix` or ends with "/" + suffix (so a namespaced bridge works unchanged).
  subscribe(suffix, callback) {
    this.wanted.push({ suffix, callback });
  }

  onText(msg) {
    switch (msg.op) {
      case "advertise":
        for (const channel of msg.channels) {
          this.channels.set(channel.id, channel);
          const want = this.wanted.find((w) => channel.topic === w.suffix ||
                                              channel.topic.endsWith("/" + w.suffix));
          if (want && channel.encoding === "json") {
            const id = this.nextId++;
            this.subscriptions.set(id, { channel, callback: want.callback });
            this.send({ op: "subscribe", subscriptions: [{ id, channelId: channel.id }] });
          }
        }
        break;
      case "unadvertise":
        for (const id of msg.channelIds) this.channels.delete(id);
        break;
      case "advertiseServices":
        for (const service of msg.services) this.services.set(service.name, service);
        break;
      case "parameterValues":
        this.handlers.onParameters?.(msg.parameters);
        break;
      case "status":
        this.handlers.onStatus?.(msg.level, msg.message);
        break;
      case "serviceCallFailure":
        this.finishCall(msg.callId, null, msg.message);
        break;
      default:
        break;                   // serverInfo, removeStatus, ...: nothing to do
    }
  }

  onBinary(view) {
    const op = view.getUint8(0);
    if (op === 1) {
      const sub = this.subscriptions.get(view.getUint32(1, true));
      if (!sub) return;
      const payload = new Uint8Array(view.buffer, view.byteOffset + 13, view.byteLength - 13);
      sub.callback(JSON.parse(decoder.decode(payload)), Number(view.getBigUint64(5, true)));
    } else if (op === 2) {
      this.handlers.onTime?.(Number(view.getBigUint64(1, true)));
    } else if (op === 3) {
      const callId = view.getUint32(5, true);
      const encodingLength = view.getUint32(9, true);
      const payload = new Uint8Array(view.buffer, view.byteOffset + 13 + encodingLength);
      this.finishCall(callId, JSON.parse(decoder.decode(payload)), null);
    }
  }

  getParameters(names) {
    this.send({ op: "getParameters", parameterNames: names, id: `get-${this.nextId++}` });
  }

  subscribeParameters(names) {
    this.send({ op: "subscribeParameterUpdates", parameterNames: names });
  }

  setParameter(name, value) {
    this.send({ op: "setParameters", parameters: [{ name, value }], id: `set-${this.nextId++}` });
  }

  // Resolves with the service's JSON response, rejects with the bridge's failure message.
  callService(name, request) {
    return new Promise((resolve, reject) => {
      const service = this.services.get(name);
      if (!service || this.ws.readyState !== WebSocket.OPEN) {
        reject(new Error(`service ${name} is not offered by the bridge (connected?)`));
        return;
      }
      const callId = this.nextId++;
      const encoding = encoder.encode("json");
      const payload = encoder.encode(JSON.stringify(request));
      const frame = new Uint8Array(13 + encoding.length + payload.length);
      const view = new DataView(frame.buffer);
      view.setUint8(0, 2);
      view.setUint32(1, service.id, true);
      view.setUint32(5, callId, true);
      view.setUint32(9, encoding.length, true);
      frame.set(encoding, 13);
      frame.set(payload, 13 + encoding.length);
      const timer = setTimeout(() => this.finishCall(callId, null, `${name}: no answer`),
                               CALL_TIMEOUT_MS);
      this.calls.set(callId, { resolve, reject, timer });
      this.ws.send(frame);
    });
  }

  finishCall(callId, response, failure) {
    const call = this.calls.get(callId);
    if (!call) return;
    this.calls.delete(callId);
    clearTimeout(call.timer);
    if (failure === null) call.resolve(response);
    else call.reject(new Error(failure));
  }
}
