# regionink batch as a Kubernetes Indexed Job (docs/FARM.md): `completions` pods share the tasks
# of a jobs file; pod k runs shard k of `completions` (JOB_COMPLETION_INDEX, set by Kubernetes
# for Indexed Jobs, with --shard-count). Every pod mounts one shared volume (ReadWriteMany:
# NFS, CephFS, a cloud file store) holding the jobs file, the graph, the models, and where the
# outputs, the reports and the one disk cache go.
#
#   kubectl apply -f deploy/k8s/batch-job.yaml
#   kubectl exec ... -- regionink batch /work/catalogue.jobs.ron --status
#
# Re-applying after failures (under a new name) does only what is not done.
apiVersion: batch/v1
kind: Job
metadata:
  name: regionink-catalogue
spec:
  completionMode: Indexed
  completions: 4          # the shard count: keep it equal to --shard-count below
  parallelism: 4
  backoffLimitPerIndex: 2 # a failed shard is retried on its own; done tasks are skipped
  maxFailedIndexes: 4
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: regionink
          image: registry.example.com/regionink:latest   # an image with the regionink binary
          workingDir: /work
          command: ["regionink", "batch", "catalogue.jobs.ron", "--shard-count", "4",
                    "--cache-dir", "/work/.regionink-cache", "--quiet"]
          env:
            - name: REGIONINK_CACHE_KEY   # authenticates the shared cache's records
              valueFrom:
                secretKeyRef: { name: regionink-cache, key: secret }
          resources:
            requests: { cpu: "2", memory: 4Gi }
            limits: { memory: 8Gi }
          volumeMounts:
            - { name: work, mountPath: /work }
      volumes:
        - name: work
          persistentVolumeClaim:
            claimName: regionink-work   # ReadWriteMany
