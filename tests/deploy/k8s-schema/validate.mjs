// Reads a JSON array of Kubernetes objects on stdin and validates each against the API schema
// of its apiVersion and kind (npm kubernetes-models: the OpenAPI schemas of Kubernetes 1.32).
// Prints one line per object; exits 1 when any object is invalid or of an unknown kind.
import { readFileSync } from "node:fs";

const objects = JSON.parse(readFileSync(0, "utf8"));
let failed = 0;
for (const obj of objects) {
  const where = `${obj.kind}/${obj.metadata?.name} (${obj.apiVersion})`;
  const [group, version] = obj.apiVersion.includes("/") ? obj.apiVersion.split("/") : ["", obj.apiVersion];
  const path = group ? `kubernetes-models/${group}/${version}` : `kubernetes-models/${version}`;
  let cls;
  try {
    cls = (await import(path))[obj.kind];
  } catch (e) {
    cls = undefined;
  }
  if (!cls) {
    console.log(`UNKNOWN ${where}: no schema for this apiVersion and kind`);
    failed++;
    continue;
  }
  try {
    new cls(obj).validate();
    console.log(`ok      ${where}`);
  } catch (e) {
    console.log(`INVALID ${where}: ${e.message}`);
    failed++;
  }
}
process.exit(failed ? 1 : 0);
