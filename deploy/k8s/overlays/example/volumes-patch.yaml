# The site's volumes: its models (read-only <name>/<version>/ folders, served with
# --models=/models: the kustomization's second patch) and its copy of the SBU data for the jobs.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: mixmatch-server
spec:
  template:
    spec:
      volumes:
        - name: models
          emptyDir: null
          persistentVolumeClaim:
            claimName: mixmatch-models
            readOnly: true
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: mixmatch-jobs
spec:
  template:
    spec:
      volumes:
        - name: sbu
          emptyDir: null
          persistentVolumeClaim:
            claimName: sbu-data
            readOnly: true
