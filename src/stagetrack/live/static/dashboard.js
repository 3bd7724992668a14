// The dashboard page: one card per station, updated from the service's server-sent events.
"use strict";

const cards = new Map();

function colour(name) {
  // A stable colour per action name, so that an action looks the same in every card.
  if (name === "NA" || name === "null" || name === "idle") return "#d9d9d9";
  let hash = 0;
  for (const c of name) hash = (hash * 31 + c.charCodeAt(0)) % 360;
  return `hsl(${hash}, 55%, 62%)`;
}

function seconds(value) {
  return value === null || value === undefined ? "—" : `${value.toFixed(1)} s`;
}

function buildCard(info) {
  const card = document.getElementById("station-card").content.firstElementChild.cloneNode(true);
  card.dataset.station = info.station;
  card.querySelector(".name").textContent = info.station;
  card.querySelector(".task").textContent = `${info.title} · ${info.tracker}`;
  const steps = card.querySelector(".steps");
  info.steps.forEach((action, index) => {
    const item = document.createElement("li");
    item.className = "step";
    item.dataset.step = index;
    item.title = `step ${index}: ${action}`;
    item.innerHTML = `<span class="index">${index}</span><span class="label"></span>`;
    item.querySelector(".label").textContent = action;
    steps.appendChild(item);
  });
  document.getElementById("stations").appendChild(card);
  cards.set(info.station, card);
}

function show(state) {
  const card = cards.get(state.station);
  if (!card) return;
  card.dataset.frame = state.frame === null ? "" : state.frame;
  card.dataset.step = state.step;
  card.classList.toggle("stale", state.stale);
  card.querySelector(".status").textContent = state.stale ? "stale: no input" : "live";
  card.querySelectorAll(".step").forEach((item) => {
    const index = Number(item.dataset.step);
    item.classList.toggle("current", index === state.step);
    item.classList.toggle("done", index < state.step);
  });
  card.querySelector(".current-step").textContent = state.step_name;
  card.querySelector(".confidence").textContent =
    state.confidence === null ? "—" : `${Math.round(state.confidence * 100)} %`;
  card.querySelector(".step-left").textContent = seconds(state.step_remaining_s);
  card.querySelector(".task-left").textContent = seconds(state.task_remaining_s);
  card.querySelector(".frame").textContent = state.frame === null ? "—" : state.frame;
  card.querySelector(".latest-action").textContent = state.action_name ? `· now: ${state.action_name}` : "";
  const recent = card.querySelector(".recent");
  const total = state.recent_actions.reduce((sum, [, frames]) => sum + frames, 0);
  recent.replaceChildren(...state.recent_actions.map(([name, frames]) => {
    const run = document.createElement("span");
    run.className = "action";
    run.textContent = name;
    run.title = `${name}: ${frames} frames`;
    run.style.flexGrow = frames / Math.max(total, 1);
    run.style.background = colour(name);
    return run;
  }));
}

async function main() {
  const stations = await (await fetch("/api/stations")).json();
  stations.forEach(buildCard);
  const connection = document.getElementById("connection");
  const events = new EventSource("/events");
  events.addEventListener("state", (event) => show(JSON.parse(event.data)));
  events.onopen = () => { connection.textContent = `${stations.length} stations · live`; };
  events.onerror = () => { connection.textContent = "connection lost, retrying…"; };
}

main();
