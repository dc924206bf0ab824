// Starts `amp-run lsp` for .mpnet files; everything else comes from the server.
const vscode = require("vscode");
const { LanguageClient } = require("vscode-languageclient/node");

let client;

function activate(context) {
  const [command, ...args] = vscode.workspace.getConfiguration("mpnet").get("server.command");
  const server = { command, args };
  client = new LanguageClient("mpnet", "Manipulation Primitive Nets", { run: server, debug: server }, {
    documentSelector: [{ scheme: "file", language: "mpnet" }],
  });
  context.subscriptions.push(client);
  return client.start();
}

function deactivate() {
  return client ? client.stop() : undefined;
}

module.exports = { activate, deactivate };
