// The operator UI's build: one page, its scripts and styles under /assets/ with content
// hashes in their names (the daemon embeds web/dist and serves them as immutable).
import { defineConfig } from 'vite';

export default defineConfig({
  base: '/',
  build: {
    outDir: 'dist',
    emptyOutDir: true,
    assetsInlineLimit: 0,
    chunkSizeWarningLimit: 1000,
  },
});
