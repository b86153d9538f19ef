// The request the page sends, as text to copy: JSON, a curl command, Python client code.
// The API key never appears in them: they read it from $COBRA_API_KEY.

const PATHS = { stability: "/v1/stability", nba: "/v1/next-best-action", counterfactual: "/v1/counterfactual" };
const METHODS = { stability: "stability", nba: "next_best_action", counterfactual: "counterfactual" };

export function endpoint(kind) {
  return PATHS[kind];
}

function shellQuote(text) {
  return `'${text.replaceAll("'", "'\\''")}'`;
}

export function curlCommand(kind, body, origin, auth, timeout) {
  const lines = [
    `curl -s -X POST ${shellQuote(origin + PATHS[kind])}`,
    `  -H 'content-type: application/json'`,
  ];
  if (timeout !== undefined) lines.push(`  -H 'x-timeout-ms: ${Math.round(timeout * 1000)}'`);
  if (auth) lines.push(`  -H "authorization: Bearer $COBRA_API_KEY"`);
  lines.push(`  -d ${shellQuote(JSON.stringify(body))}`);
  return lines.join(" \\\n");
}

/** A Python literal of a JSON value (dicts, lists, True/False/None). */
export function pythonLiteral(value, indent = "") {
  if (value === null || value === undefined) return "None";
  if (value === true) return "True";
  if (value === false) return "False";
  if (typeof value === "number") return Number.isFinite(value) ? String(value) : `float(${JSON.stringify(String(value))})`;
  if (typeof value === "string") return JSON.stringify(value);
  const inner = indent + "    ";
  if (Array.isArray(value)) {
    const flat = `[${value.map((v) => pythonLiteral(v, inner)).join(", ")}]`;
    if (flat.length <= 72) return flat;
    return `[\n${value.map((v) => inner + pythonLiteral(v, inner)).join(",\n")},\n${indent}]`;
  }
  const entries = Object.entries(value).map(([k, v]) => `${JSON.stringify(k)}: ${pythonLiteral(v, inner)}`);
  const flat = `{${entries.join(", ")}}`;
  if (flat.length <= 72) return flat;
  return `{\n${entries.map((e) => inner + e).join(",\n")},\n${indent}}`;
}

export function pythonCode(kind, body, origin, auth, timeout) {
  const { tower, outcome, ...options } = body;
  if (outcome) Object.assign(options, outcome); // the client takes stood= and moved=
  const args = tower === undefined ? [] : ["tower"];
  for (const [name, value] of Object.entries(options)) {
    const literal = name === "grid" && Array.isArray(value) && value.length === 2 ? `(${value.map(pythonLiteral).join(", ")})` : pythonLiteral(value, "    ");
    args.push(`${name}=${literal}`);
  }
  if (timeout !== undefined) args.push(`timeout=${pythonLiteral(timeout)}`);
  const key = auth ? `, api_key=os.environ["COBRA_API_KEY"]` : "";
  const reports = {
    stability: `    print(result.p_stable, result.interval, result.ess)`,
    nba: `    print(result.action, result.feasible, result.best, result.baseline)`,
    counterfactual: `    print(result.supported, result.causes, [c.p_stable for c in result.candidates])`,
  };
  const report = reports[kind];
  return [
    ...(auth ? ["import os", ""] : []),
    "from cobra_ppm_client import HttpClient",
    "",
    ...(tower === undefined ? [] : [`tower = ${pythonLiteral(tower)}`, ""]),
    `with HttpClient(${JSON.stringify(origin)}${key}) as client:`,
    `    result = client.${METHODS[kind]}(${args.join(", ")})`,
    report,
  ].join("\n");
}
