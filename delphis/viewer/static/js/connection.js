// The page's side of the event protocol: a WebSocket that pulls chunks of events.
//
// The server first sends {"type":"hello", header, problems, count, done, live}. The
// page then asks {"op":"more","from":N} and gets {"type":"events","from":N,"events":[...],
// "count","done"}; it asks again only after applying a chunk, so a huge log streams at
// the speed the page can digest it, and a live log arrives as soon as it is written.

export function connect(handlers, limit = 0) {
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  const ws = new WebSocket(`${proto}//${location.host}/ws`);
  let closedOnPurpose = false;
  const api = {
    more(from) {
      if (ws.readyState === WebSocket.OPEN) {
        ws.send(JSON.stringify(limit ? { op: "more", from, limit } : { op: "more", from }));
      }
    },
    close() { closedOnPurpose = true; ws.close(); },
  };
  ws.onmessage = (msg) => {
    let data;
    try {
      data = JSON.parse(msg.data);
    } catch (err) {
      handlers.onError?.(`the server sent a message that is not JSON (${err.message})`);
      return;
    }
    if (data.type === "hello") handlers.onHello(data, api);
    else if (data.type === "events") handlers.onEvents(data, api);
    else if (data.type === "status") handlers.onStatus?.(data.message);
    else if (data.type === "problem") handlers.onError?.(data.message);
  };
  ws.onerror = () => { if (!closedOnPurpose) handlers.onClose?.("the connection to the viewer server failed"); };
  ws.onclose = (ev) => {
    if (!closedOnPurpose) handlers.onClose?.(`the connection to the viewer server closed (code ${ev.code})`);
  };
  return api;
}
